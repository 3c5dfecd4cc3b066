"""Contact detection: make/break events from the two channels of the spring-mounted IMU (paper Sec. IV),
the sensor-earth -> robot-base alignment, and oriented contacts (point + surface normal) from a session.

    thresholds.py  Thresholds (validated), robust_noise, thresholds_from_noise
    events.py      ContactStateMachine: THE decision logic (make, hold, break, confirm), ContactEvent
    channels.py    per-sample geometry: FK at IMU times, tilt, the arm's own acceleration, the residual
    timebase.py    rebuild_imu_times: IMU times on the sensor's sample clock, shifted onto the joint clock
    alignment.py   estimate_alignment: robust earth -> base rotation from free-air samples
    estimate.py    estimate_contact: point, normal, confidence of one contact interval
    batch.py       detect / detect_session / detect_contacts (-> io.contacts.Contacts), run_machine
    streaming.py   StreamingDetector for `record`'s guarded moves (same channels, same machine)

The batch detector and the StreamingDetector both run events.ContactStateMachine on the same channels.
"""
