"""The DYNAP-SE2 chip model: limits, bias generator, calibration, mismatch, build."""
