"""Online tracking on top of the network, and peers behind the same API."""
