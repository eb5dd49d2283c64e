"""Core rules and geometry shared by both engines: UR5 kinematics, strike decoding, height maps."""
