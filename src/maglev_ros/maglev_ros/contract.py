"""The stack's ROS contract (docs/interface.md): node namespace, frame, topic names and QoS.

Topic and service names are relative, so ``--ros-args -r __ns:=/other`` moves the whole stack;
the default namespace is ``/maglev``. Arrays travel as std_msgs/Float64MultiArray with
``layout.dim[0].label`` naming the element kind ("hall", "coil", "axis"), as ros2_control's
forward_command_controller does; the element names are read-only node parameters.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

NAMESPACE = "/maglev"
FRAME_ID = "maglev_base"

HALL_VOLTAGES = "hall_voltages"
COIL_COMMAND = "coil_currents/command"
COIL_CURRENTS = "coil_currents"
POSE = "pose"
POSE_ESTIMATE = "pose/estimate"
POSE_TRUTH = "pose/truth"
REFERENCE = "reference"
SETPOINT = "setpoint"
AXIS_EFFORTS = "axis_efforts"
DIAGNOSTICS = "/diagnostics"

#: Reliable, volatile, keep-last 10, for every publisher (REP 2003's reliable default): a reliable
#: reader (a recorder) gets every message in order; the loop's own readers choose their QoS
#: (input_qos).
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: For the loop's three inputs on wall time (real time): best effort, so that no message of the
#: cycle is acknowledged (a reliable reader answers its writer's heartbeats: more packets and
#: wake-ups every cycle in every node); a sample lost on the way is a late
#: answer either way, as a retransmission would come after its period. A deep queue, so that a
#: burst of junk on a topic cannot push the stack's own samples out of it before the callback
#: runs. It matches the reliable publishers (QOS), and best-effort ones too (a sensor-data
#: publisher of another node in the plant's, the controller's or the driver's place).
LOOP_INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                            reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
#: The same inputs on simulated time (lockstep): reliable, since the plant steps once per answer
#: and a lost message would hold the loop until the plant sends its sample again.
LOCKSTEP_INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)


def input_qos(simulated: bool) -> QoSProfile:
    """The QoS of a loop input subscription: LOCKSTEP_INPUT_QOS on simulated time, else
    LOOP_INPUT_QOS (chosen when the subscription is made)."""
    return LOCKSTEP_INPUT_QOS if simulated else LOOP_INPUT_QOS

#: Scenario events (maglev_ros.events): std_msgs/String JSON, sent ahead of time by
#: ``maglev scenario run``; each node answers on SCENARIO_STATUS. Transient local and deep, so a
#: node that joins late still receives the events already sent.
SCENARIO_EVENTS = "scenario/events"
SCENARIO_STATUS = "scenario/status"
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Lockstep flow control (the plant's ``lockstep_horizon``): rosgraph_msgs/Clock, the plant time
#: the plant may not step past; the newest one counts.
HORIZON = "scenario/horizon"
HORIZON_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Failed amplifier channels: the driver's finding (std_msgs/String JSON: id, t_ns, coils, text)
#: and the controller's acknowledgement (the same id), with EVENTS_QOS.
COIL_FAULTS = "driver/coil_faults"
COIL_FAULTS_ACK = "driver/coil_faults/ack"
#: Display topics (maglev_ros.display): the machine drawn at about 30 Hz, beside the loop.
#: visualization_msgs/MarkerArray of the plant (the body at its true pose, the coils coloured
#: by their currents, the sensors) and of the controller (the body at its estimate, the
#: reference); std_msgs/Float64MultiArray of the same numbers for a live view ("display_plant":
#: t, true pose, 14 currents; "display_controller": t, estimate, reference). Best effort.
MARKERS = "markers"
MARKERS_ESTIMATE = "markers/estimate"
DISPLAY_PLANT = "display/plant"
DISPLAY_CONTROLLER = "display/controller"
DISPLAY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
#: The machine's URDF (std_msgs/String), from the plant, latched for late joiners.
ROBOT_DESCRIPTION = "robot_description"
DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
