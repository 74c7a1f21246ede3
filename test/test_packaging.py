"""ament_python layout: what `ros2 run` and `ros2 launch` find on a colcon-built install."""
import ast
import configparser
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from ros2_tire_ride.launcher import EXECUTABLES, node_commands

ROOT = Path(__file__).resolve().parents[1]


def console_scripts():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == 'console_scripts':
                    return {s.split('=')[0].strip(): s.split('=')[1].strip() for s in ast.literal_eval(v)}
    raise AssertionError('no console_scripts in setup.py')


def test_entry_points_install_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/ros2_tire_ride'
    assert cfg['install']['install_scripts'] == '$base/lib/ros2_tire_ride'
    scripts = console_scripts()
    for exe in EXECUTABLES:
        module, func = scripts[exe].split(':')
        mod = __import__(module, fromlist=[func])
        assert callable(getattr(mod, func)), exe
    assert (ROOT / 'resource' / 'ros2_tire_ride').exists()


def test_package_xml_format_3_with_exec_depends():
    pkg = ET.parse(ROOT / 'package.xml').getroot()
    assert pkg.get('format') == '3' and pkg.findtext('name') == 'ros2_tire_ride'
    deps = {e.text for e in pkg.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'geometry_msgs', 'ros2_tire_ride_msgs', 'python3-numpy',
            'python3-scipy'} <= deps
    assert pkg.find('export/build_type').text == 'ament_python'
    msgs = ET.parse(ROOT / 'msg_defs' / 'package.xml').getroot()
    assert msgs.findtext('member_of_group') == 'rosidl_interface_packages'
    cmake = (ROOT / 'msg_defs' / 'CMakeLists.txt').read_text()
    listed = set(re.findall(r'"msg/(\w+)\.msg"', cmake))
    assert listed == {p.stem for p in (ROOT / 'msg_defs' / 'msg').glob('*.msg')}


def test_launch_file_names_the_same_executables_and_parameter_file():
    """launch/ride.launch.py (real installs) and the Python launcher start the same nodes."""
    src = (ROOT / 'launch' / 'ride.launch.py').read_text()
    tree = ast.parse(src)
    execs, names = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'Node':
            kw = {k.arg: k.value for k in node.keywords}
            execs.add(kw['executable'].value)
            names.add(kw['name'].value)
            assert kw['package'].value == 'ros2_tire_ride'
    assert execs == set(EXECUTABLES) == names
    assert "'config', 'ride.yaml'" in src
    cmds = node_commands(ROOT / 'config' / 'ride.yaml', 3.0)
    for exe, argv in cmds.items():
        assert Path(argv[0]).name == exe
        assert argv[argv.index('--params-file') + 1].endswith('config/ride.yaml')
    assert 'publish_clock:=true' in cmds['road_profile_publisher']
    assert 'use_sim_time:=true' in cmds['hybrid_model_node'] and 'use_sim_time:=true' in cmds['spectral_analysis_node']
    assert "'use_sim_time': True" in src and "'publish_clock': True" in src
