//! `perch-sitl`: the SITL command line.
fn main() {}
