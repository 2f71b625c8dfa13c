"""The paper's experiments (hardware stimulus protocol) and the calibration against recordings."""
