from glob import glob

from setuptools import find_packages, setup

package_name = 'skillblend_lfd'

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
    description='DMP and GMM/GMR skills learned from demonstration.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lfd = skillblend_lfd.lfd_node:main',
            'skillblend-import = skillblend_lfd.importer:main',
        ],
    },
)
