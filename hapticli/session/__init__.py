"""The session file: one MCAP file (ROS 2 profile, CDR) per recording, written, read and repaired here."""
