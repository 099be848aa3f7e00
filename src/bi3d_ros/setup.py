from setuptools import find_packages, setup

PACKAGE = "bi3d_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["resources/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # bi3d (the ROS-free core, ../bi3d) and the ROS wheels: see package.xml.
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="bi3d developers",
    maintainer_email="bi3d@example.org",
    description=(
        "The rclpy layer of bi3d: message conversions, QoS, DDS defaults, recorder, replay, "
        "evaluation over a running stack."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bi3d_recorder = bi3d_ros.tools.recorder:main",
            "bi3d_sample_publisher = bi3d_ros.tools.sample_publisher:main",
            "bi3d_evaluate = bi3d_ros.tools.evaluate:main",
            "bi3d_generate_demos = bi3d_ros.tools.generate_demos:main",
            "bi3d_replay = bi3d_ros.tools.replay:main",
        ]
    },
)
