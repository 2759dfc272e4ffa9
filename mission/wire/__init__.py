"""What crosses between processes: the fleet's ports and system ids, the UDP socket, the
vehicle's command line, flight modes, parameter and actuator encodings, the world's
lockstep clock and a run's keys (the MAVLink dialect itself is :mod:`mission.dialect`)."""
