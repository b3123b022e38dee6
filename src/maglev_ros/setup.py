from setuptools import find_packages, setup

package_name = 'maglev_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # rclpy and the message packages come from ROS (colcon) or from the
    # ros-jazzy-* wheels in requirements.txt; they are not pip requirements.
    install_requires=['setuptools', 'numpy'],
    zip_safe=True,
    maintainer='maglev team',
    maintainer_email='maglev@example.com',
    description='ROS plumbing shared by the maglev nodes: names, QoS, codecs, diagnostics, '
                'simulated time, scheduling, parameters, the node main and the rclpy adapter.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'container = maglev_ros.container:run',
        ],
    },
)
