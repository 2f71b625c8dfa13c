"""The chip as the layers above see it: run settings (and, to come, one interface for the model, a virtual board and a DYNAP-SE2 board)."""
