"""Sequences in, samples out: benchmark readers, synthetic data, training sets."""
