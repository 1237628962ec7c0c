from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_ftc'

# The executables of `ros2 run arm_ftc <name>`; colcon installs them under lib/arm_ftc (setup.cfg).
# Each goes through arm_ftc.entry, which imports the real main (entry.TARGETS) so that Ctrl-C
# during the imports is one line, not a traceback.
NODES = {
    'plant': 'arm_ftc.entry:plant',
    'reference': 'arm_ftc.entry:reference',
    'command_filter': 'arm_ftc.entry:command_filter',
    'controller': 'arm_ftc.entry:controller',
    'recorder': 'arm_ftc.entry:recorder',
    'sim': 'arm_ftc.entry:sim',
    'report': 'arm_ftc.entry:report',
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/studies', glob('config/studies/*.yaml')),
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
