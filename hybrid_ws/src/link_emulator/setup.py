from setuptools import find_packages, setup

package_name = 'link_emulator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Hybrid loop maintainers',
    maintainer_email='maintainers@users.noreply.hybriddelay.example',
    description='Link-emulator node of the hybrid loop: delay and jitter on the computer-plant '
                'link.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': ['link_emulator = link_emulator.link_emulator:main']},
)
