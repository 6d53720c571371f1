"""One-pass evaluation: run trackers over benchmarks, score, report."""
