"""Contact detection: make/break events from the two channels of the spring-mounted IMU (paper Sec. IV),
the sensor-earth -> robot-base alignment, and oriented contacts (point + surface normal) from a session.

    thresholds.py  Thresholds (validated), robust_noise, thresholds_from_noise
    events.py      ContactStateMachine: THE decision logic (make, hold, break, confirm), ContactEvent
    channels.py    per-sample geometry: FK at IMU times, tilt, the arm's own acceleration, the residual
    timebase.py    rebuild_imu_times: IMU times on the sensor's frame clock, shifted onto the joint clock
    alignment.py   estimate_alignment: robust earth -> base rotation from free-air samples
    contacts.py    estimate_contact: point, normal, confidence of one contact interval
    batch.py       detect / detect_session / detect_contacts (-> io.contacts.Contacts), run_machine
    streaming.py   StreamingDetector for `record`'s guarded moves (same channels, same machine)
    plot.py        plot_detection: the paper's Fig. 6 for a session
    scoring.py     score: detections against simulated ground truth
    bench.py       record_bench: the scripted bench (sim world + BNO055 model along guarded moves)

The batch detector and the StreamingDetector both run events.ContactStateMachine on the same channels.
"""
