//! perch-hil: the aircraft, the transport and the logs around the supervisor.
