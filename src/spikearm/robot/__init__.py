"""ED-Scorbot: joint constants, DC-motor joint model with encoder, and the SPID controller."""
