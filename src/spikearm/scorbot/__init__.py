"""The real ED-Scorbot's host interfaces — MQTT controller protocol and UDP reference link —
spoken both ways: clients for the robot, and a digital twin that serves them from the simulated arm."""
