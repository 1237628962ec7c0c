from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_ftc'

# The executables of `ros2 run arm_ftc <name>`; colcon installs them under lib/arm_ftc (setup.cfg).
# Each goes through arm_ftc.entry, which loads the command behind a Ctrl-C guard.
NODES = {name: f'arm_ftc.entry:{name}' for name in (
    'plant', 'reference', 'command_filter', 'controller', 'recorder', 'sim', 'report')}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/studies', glob('config/studies/*.yaml')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.json')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='arm_ftc developers',
    maintainer_email='arm_ftc@example.com',
    description='Adaptive finite-time command-filtered backstepping for robot arms with backlash',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]
        + ['arm-ftc = arm_ftc.entry:arm_ftc'],
    },
)
