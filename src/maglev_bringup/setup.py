from setuptools import find_packages, setup

package_name = 'maglev_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/maglev.yaml',
                                               'config/fastdds_localhost.xml',
                                               'config/fastdds_subnet.xml',
                                               'config/foxglove_layout.json']),
        ('share/' + package_name + '/launch', ['launch/maglev.launch.py']),
        ('share/' + package_name + '/scenarios', ['scenarios/demo.yaml']),
    ],
    # rclpy and the message packages come from ROS (colcon) or from the
    # ros-jazzy-* wheels in requirements.txt; they are not pip requirements.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='maglev team',
    maintainer_email='maglev@example.com',
    description='Launch file, parameter file, Fast DDS profile and scenarios of the maglev stack.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [],
    },
)
