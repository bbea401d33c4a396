"""Column layout of the simulated ego state array (P, 41, 11), as NAVSIM's StateIndex (§0)."""

X, Y, HEADING, VX, VY, AX, AY, STEERING, STEERING_RATE, YAW_RATE, YAW_ACCEL = range(11)
STATE_SIZE = 11
