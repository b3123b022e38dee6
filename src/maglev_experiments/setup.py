from setuptools import find_packages, setup

package_name = 'maglev_experiments'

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
    install_requires=['setuptools', 'numpy', 'scipy', 'numba'],
    zip_safe=True,
    maintainer='maglev team',
    maintainer_email='maglev@example.com',
    description='The offline closed loop and the experiments on it (the paper reproduced, beyond the paper).',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [],
    },
)
