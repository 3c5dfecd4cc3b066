"""Contact detection: make/break events from the two channels of the spring-mounted IMU (paper Sec. IV),
the sensor-earth -> robot-base alignment, and oriented contacts (point + surface normal) from a session.

The decision logic lives once, in events.ContactStateMachine; the batch detector (batch.py) and the
online StreamingDetector (streaming.py, used by `record` for guarded moves) both run it.
"""
