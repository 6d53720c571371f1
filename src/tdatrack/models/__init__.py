"""The TCTrack network that TDA-Track trains, one module per block."""
