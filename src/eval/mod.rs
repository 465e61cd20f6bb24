//! Benchmarks of the learned placement (the paper's Tables 1–2); placeholder while being written.
