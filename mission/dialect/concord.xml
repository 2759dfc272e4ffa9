<?xml version="1.0"?>
<mavlink>
  <!-- Concord: consensus missions over MAVLink (the thesis's distributed structure).
       Message ids 44000-44099: no public dialect uses this range (common 300-10000,
       ASLUAV 8000-8999, uAvionix 10001-10999, ardupilotmega 11000-11999,
       icarous 42000-42999, cubepilot 50000-50099, csAirLink 52000-52099,
       storm32 60000-60049, AVSSUAS 60050-60099).
       Positions are in the arena frame (ENU, metres); times are mission time in ms
       from the mission's start. Clients that do not know this dialect ignore it.
       44000-44003 were version 3's protocol-specific messages (one per thesis protocol's
       exchange); version 4 carries every protocol's in CONCORD_SETUP and
       CONCORD_STATE_VECTOR, and those ids stay unused so that old logs cannot be misread. -->
  <include>common.xml</include>
  <version>4</version>
  <dialect>0</dialect>
  <enums>
    <enum name="CONCORD_VECTOR_PART">
      <description>What a CONCORD_STATE_VECTOR carries: a round of a synchronous protocol (the ground station samples every agent at t_k and relays the states), or a broadcast of an asynchronous one (each vehicle checks its own trigger and the ground station, as the network, relays what it sends).</description>
      <entry value="1" name="CONCORD_VECTOR_ROUND"><description>Round k: its common values (the protocol's gains); count = how many NEIGHBOUR vectors make the round.</description></entry>
      <entry value="2" name="CONCORD_VECTOR_OWN"><description>Round k: the receiver's own exchanged state z_i(t_k).</description></entry>
      <entry value="3" name="CONCORD_VECTOR_NEIGHBOUR"><description>Round k: the exchanged state z_j(t_k) of neighbour j = about, weight = a_ij(t_k).</description></entry>
      <entry value="4" name="CONCORD_VECTOR_BROADCAST"><description>Vehicle to the network (target_system 0): its sample when its trigger fired; NaN where a component is not carried.</description></entry>
      <entry value="5" name="CONCORD_VECTOR_DELIVERY"><description>The network to a vehicle: the broadcast of about, weight = a_ij (to the sender itself: its echo, weight NaN).</description></entry>
    </enum>
    <enum name="CONCORD_STATE">
      <description>Where a vehicle is in a consensus mission.</description>
      <entry value="0" name="CONCORD_STATE_IDLE"><description>No consensus mission loaded.</description></entry>
      <entry value="1" name="CONCORD_STATE_READY"><description>Set up, waiting for the first sample or its start offset.</description></entry>
      <entry value="2" name="CONCORD_STATE_RUNNING"><description>Executing the protocol.</description></entry>
      <entry value="3" name="CONCORD_STATE_PAUSED"><description>Holding: robots stopped, quadrotors hovering.</description></entry>
      <entry value="4" name="CONCORD_STATE_DONE"><description>Consensus reached, holding.</description></entry>
      <entry value="5" name="CONCORD_STATE_ABORTED"><description>Aborted: robots hold, quadrotors hover then land.</description></entry>
    </enum>
    <enum name="CONCORD_ROLE">
      <description>What a participant of a world is (CONCORD_WORLD_JOIN).</description>
      <entry value="1" name="CONCORD_ROLE_ROVER"><description>A ground robot: a 0.34 m disc in the arena's contacts.</description></entry>
      <entry value="2" name="CONCORD_ROLE_QUAD"><description>A quadrotor: passes over robots once above the floor.</description></entry>
      <entry value="3" name="CONCORD_ROLE_GROUND_STATION"><description>The ground station: acts at each boundary on the vehicles' states there.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="44004" name="CONCORD_STATUS">
      <description>Vehicle to ground station: its consensus state, at 2 Hz and on change.</description>
      <field type="uint32_t" name="mission_id">Mission run (0: none).</field>
      <field type="uint8_t" name="state" enum="CONCORD_STATE">State.</field>
      <field type="uint32_t" name="k">Last round executed (synchronous protocols) or check count (asynchronous).</field>
      <field type="float" name="target_x" units="m">Where its controller is heading, arena frame.</field>
      <field type="float" name="target_y" units="m">Where its controller is heading, arena frame.</field>
      <field type="uint32_t" name="checks">Trigger checks so far (asynchronous protocols).</field>
      <field type="uint32_t" name="broadcasts">Broadcasts so far.</field>
    </message>
    <message id="44005" name="CONCORD_WORLD_JOIN">
      <description>Participant to world: take part in the world's lockstep (sent until a CONCORD_TIME_GRANT answers, and again to rejoin).</description>
      <field type="uint64_t" name="time_us" units="us">Where the participant's simulated clock is.</field>
      <field type="double" name="x" units="m">Position, arena frame (vehicles).</field>
      <field type="double" name="y" units="m">Position, arena frame (vehicles).</field>
      <field type="double" name="heading" units="rad">Heading anticlockwise from +x (vehicles).</field>
      <field type="uint8_t" name="sysid">The participant's MAVLink system id.</field>
      <field type="uint8_t" name="role" enum="CONCORD_ROLE">What it is.</field>
      <extensions/>
      <field type="uint8_t" name="network">MAVLink network of sysid: a fleet of more than 250 vehicles is split into MAVLink networks of at most 250, each on its own ground-station port (0 in smaller fleets).</field>
    </message>
    <message id="44006" name="CONCORD_TIME_REACHED">
      <description>Participant to world: it has run up to time_us (the end of its last grant) and waits.</description>
      <field type="uint64_t" name="time_us" units="us">Simulated time reached.</field>
      <field type="uint64_t" name="next_us" units="us">The earliest later instant it needs a boundary at (0: none).</field>
      <field type="double" name="x" units="m">Position at time_us, arena frame (vehicles).</field>
      <field type="double" name="y" units="m">Position at time_us, arena frame (vehicles).</field>
      <field type="double" name="z" units="m">Height at time_us (vehicles).</field>
      <field type="double" name="heading" units="rad">Heading at time_us, anticlockwise from +x (vehicles).</field>
      <field type="float" name="vx" units="m/s">Velocity along x (vehicles).</field>
      <field type="float" name="vy" units="m/s">Velocity along y (vehicles).</field>
      <field type="uint32_t" name="sent">Datagrams sent so far on its link to the world's ground station (vehicles).</field>
      <field type="uint8_t" name="sysid">The participant's system id.</field>
      <extensions/>
      <field type="uint8_t" name="network">MAVLink network of sysid: a fleet of more than 250 vehicles is split into MAVLink networks of at most 250, each on its own ground-station port (0 in smaller fleets).</field>
    </message>
    <message id="44007" name="CONCORD_TIME_GRANT">
      <description>World to participant: run from time_us to until_us. To a vehicle, first take the datagrams its ground station sent (expect) and the contact correction at time_us; to the ground station with until_us = time_us, act at time_us on the CONCORD_WORLD_STATEs just sent (states of them).</description>
      <field type="uint64_t" name="time_us" units="us">Where the grant starts (the boundary the world is at).</field>
      <field type="uint64_t" name="until_us" units="us">How far the participant may run.</field>
      <field type="double" name="x" units="m">Robots: position at time_us after contacts (NaN: unchanged).</field>
      <field type="double" name="y" units="m">Robots: position at time_us after contacts (NaN: unchanged).</field>
      <field type="float" name="real_time_factor">Simulated seconds per wall second lately.</field>
      <field type="uint32_t" name="expect">Datagrams the ground station has sent to this participant so far: take them before running on.</field>
      <field type="uint16_t" name="states">Ground station: how many CONCORD_WORLD_STATE came for time_us.</field>
      <field type="uint8_t" name="target_system">The participant.</field>
      <extensions/>
      <field type="uint8_t" name="target_network">MAVLink network of target_system: a fleet of more than 250 vehicles is split into MAVLink networks of at most 250, each on its own ground-station port (0 in smaller fleets).</field>
    </message>
    <message id="44008" name="CONCORD_WORLD_STATE">
      <description>World to ground station: one vehicle's state at a boundary, after contacts.</description>
      <field type="uint64_t" name="time_us" units="us">The boundary.</field>
      <field type="double" name="x" units="m">Position, arena frame.</field>
      <field type="double" name="y" units="m">Position, arena frame.</field>
      <field type="double" name="z" units="m">Height.</field>
      <field type="double" name="heading" units="rad">Heading anticlockwise from +x.</field>
      <field type="float" name="vx" units="m/s">Velocity along x.</field>
      <field type="float" name="vy" units="m/s">Velocity along y.</field>
      <field type="uint32_t" name="sent">Datagrams the vehicle has sent to the ground station so far: take them before acting.</field>
      <field type="uint8_t" name="target_system">The ground station.</field>
      <field type="uint8_t" name="sysid">The vehicle.</field>
      <field type="uint8_t" name="role" enum="CONCORD_ROLE">What it is.</field>
      <extensions/>
      <field type="uint8_t" name="network">MAVLink network of sysid: a fleet of more than 250 vehicles is split into MAVLink networks of at most 250, each on its own ground-station port (0 in smaller fleets).</field>
    </message>
    <message id="44009" name="CONCORD_TIME_FLOW">
      <description>Ground station to world, before its CONCORD_TIME_REACHED: how many datagrams it has sent to one vehicle so far (only for vehicles it sent to since the last).</description>
      <field type="uint32_t" name="sent">Datagrams sent to that vehicle so far.</field>
      <field type="uint8_t" name="sysid">The ground station.</field>
      <field type="uint8_t" name="receiver">The vehicle.</field>
      <extensions/>
      <field type="uint8_t" name="receiver_network">MAVLink network of receiver: a fleet of more than 250 vehicles is split into MAVLink networks of at most 250, each on its own ground-station port (0 in smaller fleets).</field>
    </message>
    <message id="44010" name="CONCORD_OUTSIDE_ACTION">
      <description>Vehicle to ground station: it took, or refused, something that acts (a command, a mode, a parameter, a mission, setpoints) from a link other than the ground station's. Sent for every command; for other messages at most once a second per kind (count says how many since the last).</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">When, vehicle time.</field>
      <field type="uint32_t" name="message_id">The message taken or refused (COMMAND_LONG, PARAM_SET, ...).</field>
      <field type="uint16_t" name="command" enum="MAV_CMD">The command (COMMAND_LONG, COMMAND_INT, SET_MODE as DO_SET_MODE); 0 for other messages.</field>
      <field type="uint16_t" name="count">Messages of this kind on this link since the last report (1 for a command).</field>
      <field type="uint8_t" name="link">The vehicle's link it came on (1: the API link).</field>
      <field type="uint8_t" name="source_system">Its sender's system id.</field>
      <field type="uint8_t" name="source_component">Its sender's component id.</field>
      <field type="uint8_t" name="result" enum="MAV_RESULT">The answer to a command; ACCEPTED for another message taken, DENIED for one refused.</field>
      <field type="uint8_t" name="signed">1 if it was signed with the fleet's key.</field>
      <field type="uint8_t" name="refused">1 if the link refused it (read-only to unsigned senders).</field>
    </message>
    <message id="44011" name="CONCORD_SETUP">
      <description>Ground station to vehicle: its part of a consensus mission (protocol 0: the end of one). Answered by CONCORD_STATUS.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="mission_id">Identifies the mission run; every later Concord message carries it.</field>
      <field type="uint32_t" name="protocol">The protocol: the CRC-32 of its name (0: the mission named by mission_id ends).</field>
      <field type="uint8_t" name="agent_count">Number of agents in the mission (protocol 0: the CONCORD_STATE it ends in).</field>
      <field type="float" name="start_offset" units="s">This vehicle's own clock offset t_0^i (asynchronous protocols; 0 otherwise).</field>
      <field type="float" name="rotate_speed" units="m/s">Robots: wheel speed when turning in place.</field>
      <field type="float" name="safety_height" units="m">Quadrotors: height to fly at.</field>
      <field type="uint8_t" name="length">How many of values are used.</field>
      <field type="float[32]" name="values">The protocol's parameters for this vehicle, p_i.</field>
      <extensions/>
      <field type="uint16_t" name="agents">Number of agents, when more than 255 (agent_count is then 255; 0: agent_count says).</field>
      <field type="uint16_t" name="agent">The receiver's agent (its mission id) when that is not its system id (a fleet of more than 250 vehicles; 0: it is).</field>
    </message>
    <message id="44012" name="CONCORD_STATE_VECTOR">
      <description>Any protocol's exchange: a round's common values or a sampled state (ground station to vehicle), or a broadcast (vehicle to the network and the network to vehicles), as part says. At most 32 values.</description>
      <field type="uint8_t" name="target_system">Receiver (0: from a vehicle to the network).</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="mission_id">Mission run.</field>
      <field type="uint32_t" name="protocol">The protocol of the mission (as CONCORD_SETUP's).</field>
      <field type="uint8_t" name="part" enum="CONCORD_VECTOR_PART">What the values are.</field>
      <field type="uint32_t" name="k">Round k (synchronous), or the sender's broadcast counter (asynchronous).</field>
      <field type="uint32_t" name="t" units="ms">t_k, or when the broadcast was sampled on the sender's clock; mission time.</field>
      <field type="uint32_t" name="t_next" units="ms">t_{k+1} (ROUND; 0 otherwise).</field>
      <field type="uint8_t" name="about">The system whose state the values are (OWN, NEIGHBOUR, BROADCAST, DELIVERY).</field>
      <field type="uint8_t" name="count">ROUND: how many NEIGHBOUR vectors round k has for the receiver.</field>
      <field type="uint8_t" name="graph">ROUND: index of G(t_k) in the mission's list of graphs.</field>
      <field type="float" name="weight">a_ij (NEIGHBOUR, DELIVERY to a neighbour; NaN otherwise).</field>
      <field type="uint8_t" name="length">How many of values are used.</field>
      <field type="float[32]" name="values">The values; NaN marks a component a broadcast does not carry.</field>
      <extensions/>
      <field type="uint16_t" name="about_agent">The agent (mission id) the values are of, when above 255 (about is then 255; 0: about says).</field>
      <field type="uint16_t" name="neighbours">ROUND: how many NEIGHBOUR vectors, when more than 255 (count is then 255; 0: count says).</field>
    </message>
  </messages>
</mavlink>
