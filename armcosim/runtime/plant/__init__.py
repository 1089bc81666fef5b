"""The plant side of the runtime: the nonlinear arm with load (eq. 1), the linear model (4), the
2-DOF arm, and the sensor models."""
