"""Hardware links: CiA 402 joints over CANopen, the BNO055 fingertip sensor over serial, the shared clock."""
