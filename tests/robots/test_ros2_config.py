"""ROS 2 link configuration: topic names, QoS profiles, the Cyclone DDS XML. No participant here."""

import argparse
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra

from cyclonedds.qos import Policy  # noqa: E402

from twinnav.errors import UserError  # noqa: E402
from twinnav.robots.ros2 import config as c  # noqa: E402
from twinnav.robots.ros2 import setup  # noqa: E402

NS = "{https://cdds.io/config}"


def test_husky_defaults():
    cfg = c.Ros2Config()
    assert cfg.cmd_vel == "/a200_0000/cmd_vel"
    assert cfg.odom == "/a200_0000/platform/odom"
    assert cfg.scan == "/a200_0000/sensors/lidar2d_0/scan"
    assert c.dds_topic(cfg.scan) == "rt/a200_0000/sensors/lidar2d_0/scan"
    assert (cfg.domain_id, cfg.twist_stamped) == (0, None)  # None: discovered


def test_husky_variants():
    cfg = c.Ros2Config.husky("0421", filtered_odom=True, twist_stamped=True, domain_id=7)
    assert cfg.odom == "/a200_0421/platform/odom/filtered"
    assert cfg.cmd_vel == "/a200_0421/cmd_vel"
    assert (cfg.domain_id, cfg.twist_stamped) == (7, True)


def test_from_env_reads_ros_domain_id(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert c.Ros2Config.from_env().domain_id == 42
    assert c.Ros2Config.from_env(domain_id=3).domain_id == 3


@pytest.mark.parametrize(
    ("namespace", "name", "full"),
    [
        ("/a200_0000", "cmd_vel", "/a200_0000/cmd_vel"),
        ("/a200_0000/", "cmd_vel", "/a200_0000/cmd_vel"),
        ("/a200_0000", "/cmd_vel", "/cmd_vel"),
        ("", "cmd_vel", "/cmd_vel"),
        ("/", "front/scan", "/front/scan"),
        ("robot", "odom", "/robot/odom"),
    ],
)
def test_resolve_topic(namespace, name, full):
    assert c.resolve_topic(namespace, name) == full


@pytest.mark.parametrize("name", ["", "a//b", "9lives", "cmd-vel", "scan/", "a b"])
def test_resolve_topic_rejects_invalid_names(name):
    with pytest.raises(ValueError):
        c.resolve_topic("/ns", name)


def test_config_validates():
    with pytest.raises(ValueError):
        c.Ros2Config(domain_id=233)
    with pytest.raises(ValueError):
        c.Ros2Config(scan_topic="bad name")
    with pytest.raises(ValueError):
        c.dds_topic("relative/name")


def test_qos_profiles_follow_ros_conventions():
    scan = c.SENSOR_DATA_QOS.to_dds()
    assert scan[Policy.Reliability] == Policy.Reliability.BestEffort
    assert scan[Policy.History] == Policy.History.KeepLast(5)
    default = c.DEFAULT_QOS.to_dds()
    assert isinstance(default[Policy.Reliability], Policy.Reliability.Reliable)
    assert default[Policy.History] == Policy.History.KeepLast(10)
    assert default[Policy.Durability] == Policy.Durability.Volatile
    cfg = c.Ros2Config()
    assert (cfg.scan_qos, cfg.odom_qos, cfg.cmd_vel_qos) == (
        c.SENSOR_DATA_QOS,
        c.DEFAULT_QOS,
        c.DEFAULT_QOS,
    )
    writer = c.DEFAULT_QOS.to_dds(writer=True)
    assert writer[Policy.DataRepresentation] == Policy.DataRepresentation(
        use_cdrv0_representation=True
    )


def test_loopback_xml():
    root = ET.fromstring(c.dds_config_xml())
    domain = root.find(f"{NS}Domain")
    assert domain.get("Id") == "any"
    iface = domain.find(f"{NS}General/{NS}Interfaces/{NS}NetworkInterface")
    assert iface.get("name") == "lo"
    assert domain.find(f"{NS}General/{NS}AllowMulticast").text == "false"
    assert domain.find(f"{NS}Discovery/{NS}ParticipantIndex").text == "auto"
    peers = domain.findall(f"{NS}Discovery/{NS}Peers/{NS}Peer")
    assert [p.get("address") for p in peers] == ["127.0.0.1"]


def test_robot_interface_xml():
    root = ET.fromstring(c.dds_config_xml("wlan0", multicast=True))
    assert root.find(f".//{NS}NetworkInterface").get("name") == "wlan0"
    assert root.find(f".//{NS}AllowMulticast").text == "true"
    assert root.find(f".//{NS}Peers") is None
    with pytest.raises(ValueError, match="peer"):
        c.dds_config_xml("eth0")  # neither multicast nor a peer: nobody would be discovered
    with pytest.raises(ValueError):
        c.dds_config_xml('lo"/><Evil')


def test_write_dds_config(tmp_path):
    uri = c.write_dds_config(tmp_path / "dds.xml")
    assert uri.startswith("file://") and uri.endswith("/dds.xml")
    assert ET.parse(tmp_path / "dds.xml").getroot().tag == f"{NS}CycloneDDS"
    env = c.use_dds_config(uri, {})
    assert env == {"CYCLONEDDS_URI": uri}


def test_domain_id_for_process():
    ids = {c.domain_id_for_process(pid) for pid in range(1000, 1300)}
    assert ids <= set(range(1, c.MAX_SAFE_DOMAIN_ID + 1))
    assert c.domain_id_for_process(1000) != c.domain_id_for_process(1001)
    assert c.domain_id_for_process(1000, offset=1) == c.domain_id_for_process(1001)


def test_setup_checks_domain_ids_interfaces_and_namespaces_with_one_line(monkeypatch):
    def args(*argv):
        parser = argparse.ArgumentParser()
        setup.add_ros2_arguments(parser)
        return parser.parse_args(list(argv))

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert setup.config_from_args(args("--domain-id", "232")).domain_id == 232
    assert setup.config_from_args(args()).domain_id == 0
    for argv, words in [
        (("--domain-id", "233"), "--domain-id must be in 0..232"),
        (("--domain-id", "-1"), "--domain-id must be in 0..232"),
        (("--namespace", "9lives"), "--namespace '9lives'"),
    ]:
        with pytest.raises(UserError, match=words):
            setup.config_from_args(args(*argv))
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    with pytest.raises(UserError, match="ROS_DOMAIN_ID='abc' is not an integer"):
        setup.config_from_args(args())
    monkeypatch.setenv("ROS_DOMAIN_ID", "500")
    with pytest.raises(UserError, match="ROS_DOMAIN_ID must be in 0..232"):
        setup.config_from_args(args())
    assert "lo" in setup.network_interfaces()
    with pytest.raises(UserError, match="no such network interface"):
        with setup.ros2_setup(args("--interface", "nosuch0", "--domain-id", "1")):
            pass


def test_stale_xml_of_dead_processes_is_swept_and_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead_pid = int(dead.stdout)
    stale = tmp_path / f"twinnav-cyclonedds-{dead_pid}-abc123.xml"
    mine = tmp_path / f"twinnav-cyclonedds-{os.getpid()}-def456.xml"
    other = tmp_path / "twinnav-cyclonedds-notapid.xml"  # not our pattern: left alone
    for path in (stale, mine, other):
        path.write_text("<CycloneDDS/>")
    assert setup.remove_stale_configs(tmp_path) == [stale]
    assert not stale.exists() and mine.exists() and other.exists()


def test_the_xml_is_removed_when_the_context_ends_by_an_exception(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    with pytest.raises(RuntimeError, match="boom"):
        with setup.ros2_setup(argparse.Namespace(loopback=True, domain_id=3)) as (cfg, note):
            (path,) = tmp_path.glob("twinnav-cyclonedds-*.xml")
            assert os.environ["CYCLONEDDS_URI"] == path.as_uri() and "loopback" in note
            assert cfg.domain_id == 3
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == [] and "CYCLONEDDS_URI" not in os.environ
