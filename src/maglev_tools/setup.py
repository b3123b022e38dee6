from setuptools import find_packages, setup

package_name = 'maglev_tools'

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
    install_requires=['setuptools', 'numpy', 'pyyaml', 'mcap', 'rosbags', 'matplotlib'],
    zip_safe=True,
    maintainer='maglev team',
    maintainer_email='maglev@example.com',
    description='The maglev command: process management, introspection, bags, plots, the demo.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'maglev = maglev_tools.cli:main',
        ],
    },
)
