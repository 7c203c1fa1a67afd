from glob import glob

from setuptools import find_packages, setup

package_name = 'skillblend_admittance'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skillblend developers',
    maintainer_email='dev@skillblend.invalid',
    description='Admittance hand-guiding and demonstration recording.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'admittance = skillblend_admittance.admittance_node:main',
            'recorder = skillblend_admittance.recorder_node:main',
        ],
    },
)
