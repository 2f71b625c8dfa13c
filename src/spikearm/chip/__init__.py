"""The chip as the layers above see it: a chip instance made from a spec or from an exported
configuration (`instance`), and the run settings (`settings`)."""
