"""Hardware links: CiA 402 joints over CANopen, the BNO055 fingertip sensor over serial, the shared clock."""


def one_line(exc: BaseException) -> str:
    """A driver exception's text on one line, for HardwareError messages."""
    return " ".join(str(exc).split()) or type(exc).__name__
