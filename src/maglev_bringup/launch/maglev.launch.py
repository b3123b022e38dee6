"""The maglev stack on a ROS install: what ``maglev up`` starts, for ``ros2 launch``.

    ros2 launch maglev_bringup maglev.launch.py [namespace:=maglev] [lockstep:=true]
                                                [one_process:=true] [nodes:=plant,driver]
                                                [discovery:=localhost|subnet]

The plant (maglev_sim), the controller (maglev_control) and the lifecycle driver (maglev_driver)
in one namespace (default /maglev), each with the installed
share/maglev_bringup/config/maglev.yaml as its parameter file. ``lockstep:=true`` sets the plant's
``mode:=lockstep`` and ``use_sim_time:=true`` on the other two, as ``maglev up --lockstep`` does.
The driver is configured once it has started and activated once configuring has brought it to
``inactive`` (as the ros2/demos lifecycle launch files do). Only that transition activates it: a
driver that deactivates itself after a watchdog trip stays inactive until someone activates it
again, as with ``maglev up``. ``one_process:=true`` runs the three nodes in one process and one
executor thread instead (maglev_ros's ``container``, as ``maglev up --one-process``), each with
its own arguments; the container configures and activates the driver itself (``--activate``):
launch_ros's lifecycle events reach only a process that holds one lifecycle node.

``nodes:=`` starts a subset of the three (a split stack: the rig's plant and driver on one
host, the controller on another, as ``maglev up --nodes``); ``discovery:=`` sets the discovery
range, ``localhost`` or ``subnet`` (the local network, on maglev's UDP profile
config/fastdds_subnet.xml with the static peers of ROS_STATIC_PEERS), as ``maglev up
--discovery`` does; left out, the launching shell's range applies. A split or subnet stack runs
in real time: with lockstep:=true it is refused. Its domain is the shell's ROS_DOMAIN_ID, the same
on every host.

Each node exits when the launch process ends, however it ends (``MAGLEV_PARENT_PID``, see
maglev_ros.lifeline). Unlike ``maglev up`` this does not choose a ROS_DOMAIN_ID or limit
discovery to localhost: the launching shell's ROS environment applies (or ``discovery:=``).
LOCALHOST and SUBNET discovery get maglev's Fast DDS profiles as ``maglev up``'s nodes do
(``maglev_bringup.environment.transport``: UDP without the shared-memory transport, whose
~333 ms stalls when another participant appears would trip the driver's watchdog).

tests/unit/test_launch_file.py checks (without launching: the ``launch`` packages are not on
PyPI) that NODES, PARAMS_FILE and LOCKSTEP_PARAMETERS agree with ``maglev_tools.process``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

# (package, executable) of each node, in start order; the node name is the executable's.
NODES = (('maglev_sim', 'plant'), ('maglev_control', 'controller'), ('maglev_driver', 'driver'))
LIFECYCLE_NODES = ('driver',)
# one_process:=true: the container (package, executable) and the module of each node it loads
CONTAINER = ('maglev_ros', 'container')
COMPONENTS = {'plant': 'maglev_sim.plant_node', 'controller': 'maglev_control.controller_node',
              'driver': 'maglev_driver.driver_node'}
# the parameter file, relative to share/maglev_bringup
PARAMS_FILE = ('config', 'maglev.yaml')
# discovery:= and the ROS_AUTOMATIC_DISCOVERY_RANGE each value means ('': the shell's)
DISCOVERY = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET'}
# parameters set on top of the file when lockstep:=true
LOCKSTEP_PARAMETERS = {
    'plant': {'mode': 'lockstep'},
    'controller': {'use_sim_time': True},
    'driver': {'use_sim_time': True},
}


def _is_true(text, name='lockstep'):
    value = text.strip().lower()
    if value in ('true', '1', 'yes', 'on'):
        return True
    if value in ('false', '0', 'no', 'off', ''):
        return False
    raise ValueError(f"{name} must be true or false, not {text!r}")


def _param_text(value):
    return ('true' if value else 'false') if isinstance(value, bool) else str(value)


def _node_names(text):
    """nodes:= as the node names in start order; ValueError naming an unknown one."""
    known = [name for _, name in NODES]
    words = [w.strip() for w in text.split(',') if w.strip()]
    bad = [w for w in words if w not in known]
    if bad or not words:
        raise ValueError(f"nodes must be one or more of {', '.join(known)} separated by "
                         f"commas, not {text!r}")
    return [name for name in known if name in words]


def _discovery(text):
    """discovery:= as a ROS_AUTOMATIC_DISCOVERY_RANGE, or None for the shell's."""
    value = text.strip().lower()
    if value == '':
        return None
    if value not in DISCOVERY:
        raise ValueError(f"discovery must be {' or '.join(DISCOVERY)} (or left out), not "
                         f"{text!r}")
    return DISCOVERY[value]


def _container(namespace, lockstep, params_file, env, names):
    """The nodes ``names`` in one process (maglev_ros's container), each with its own ROS
    arguments, the driver configured and activated by the container."""
    arguments = ['--activate']
    for _, executable in NODES:
        if executable not in names:
            continue
        arguments += ['--node', COMPONENTS[executable], '--ros-args', '--params-file',
                      params_file, '-r', f'__ns:={namespace}']
        for key, value in (LOCKSTEP_PARAMETERS[executable] if lockstep else {}).items():
            arguments += ['-p', f'{key}:={_param_text(value)}']
    package, executable = CONTAINER
    return Node(package=package, executable=executable, arguments=arguments, output='screen',
                emulate_tty=True, additional_env=env)


def _configure_and_activate(node, name):
    """Actions around the lifecycle ``node`` (named ``name``): activate it once configuring has
    made it inactive, start it, ask it to configure."""
    activate = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=node, start_state='configuring', goal_state='inactive',
        entities=[
            LogInfo(msg=f"maglev: '{name}' is configured, activating it"),
            EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                        transition_id=Transition.TRANSITION_ACTIVATE)),
        ]))
    configure = EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                            transition_id=Transition.TRANSITION_CONFIGURE))
    return [activate, node, configure]


def _transport_env(discovery_range=None):
    """The variables the nodes get beside the shell's: the discovery range asked for (None:
    the shell's) and what ``environment.transport`` changes for it ({} if nothing)."""
    from maglev_bringup import environment

    env = dict(os.environ)
    wanted = dict(env)
    if discovery_range is not None:
        wanted['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
    return {k: v for k, v in environment.transport(wanted).items() if env.get(k) != v}


def _nodes(context):
    namespace = '/' + LaunchConfiguration('namespace').perform(context).strip('/')
    lockstep = _is_true(LaunchConfiguration('lockstep').perform(context))
    names = _node_names(LaunchConfiguration('nodes').perform(context))
    discovery_range = _discovery(LaunchConfiguration('discovery').perform(context))
    subnet = (discovery_range or os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')) == 'SUBNET'
    if lockstep and (len(names) < len(NODES) or subnet):
        raise ValueError("lockstep runs on one host: a split (nodes:=) or subnet stack runs in "
                         "real time (leave out lockstep:=true)")
    params_file = os.path.join(get_package_share_directory('maglev_bringup'), *PARAMS_FILE)
    # the nodes end with the launch process, however it ends (maglev_ros.lifeline)
    node_env = {**_transport_env(discovery_range), 'MAGLEV_PARENT_PID': str(os.getpid())}
    if _is_true(LaunchConfiguration('one_process').perform(context), 'one_process'):
        return [_container(namespace, lockstep, params_file, node_env, names)]
    actions = []
    for package, executable in NODES:
        if executable not in names:
            continue
        parameters = [params_file]  # launch_ros passes it as --params-file
        if lockstep:
            parameters.append(LOCKSTEP_PARAMETERS[executable])
        kwargs = dict(package=package, executable=executable, name=executable,
                      namespace=namespace, parameters=parameters, output='screen',
                      emulate_tty=True)
        kwargs['additional_env'] = node_env
        if executable in LIFECYCLE_NODES:
            actions += _configure_and_activate(LifecycleNode(**kwargs), executable)
        else:
            actions.append(Node(**kwargs))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='maglev',
                              description='namespace of the three nodes'),
        DeclareLaunchArgument('lockstep', default_value='false',
                              description='true: plant mode:=lockstep, use_sim_time:=true '
                                          'on the controller and the driver'),
        DeclareLaunchArgument('one_process', default_value='false',
                              description='true: the three nodes in one process and one '
                                          'executor thread (maglev_ros container)'),
        DeclareLaunchArgument('nodes', default_value='plant,controller,driver',
                              description='the nodes to start here, comma-separated (a split '
                                          'stack: plant,driver on the rig, controller on '
                                          'another host)'),
        DeclareLaunchArgument('discovery', default_value='',
                              description='localhost or subnet (default: the shell\'s '
                                          'ROS_AUTOMATIC_DISCOVERY_RANGE)'),
        OpaqueFunction(function=_nodes),
    ])
