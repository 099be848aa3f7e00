from bi3d.data.bags import bag_metadata, bag_topics, bi3d_typestore
from bi3d.samples import sample_keypose
from bi3d_ros.episode_bags import EpisodeBags


def _cdr(step: int) -> bytes:
    from rclpy.serialization import serialize_message

    from bi3d_ros.conversions import keypose_to_msg

    store = bi3d_typestore()
    name = "bi3d_msgs/msg/BimanualKeypose"
    # Re-serialise with rosbags: rclpy's CDR has uninitialised padding.
    return store.serialize_cdr(store.deserialize_cdr(
        serialize_message(keypose_to_msg(sample_keypose(0, step))), name), name)


def test_messages_go_to_the_bag_of_their_episode(tmp_path):
    bags = EpisodeBags(tmp_path, {"checkpoint": "c.pt"})
    kp = "bi3d_msgs/msg/BimanualKeypose"
    bags.write("/bi3d/keypose", kp, 1, _cdr(0))  # before any episode, untagged: dropped
    bags.write("/bi3d/keypose", kp, 1, _cdr(5), episode_id="ep-1")  # before its status: kept
    bags.on_episode("ep-1", {"task": "lift_tray", "seed": "1"})
    bags.write("/bi3d/keypose", kp, 2, _cdr(1))
    bags.write("/bi3d/joint_states", kp, 3, _cdr(2))  # no id: current episode
    bags.on_episode("ep-2", {"task": "lift_tray", "seed": "2"})
    bags.write("/bi3d/keypose", kp, 4, _cdr(3), episode_id="ep-1")  # late, still routed
    bags.write("/bi3d/keypose", kp, 5, _cdr(4))
    bags.on_episode("ep-1", {"result": "SUCCESS"})
    paths = bags.close()
    assert bags.dropped == 1
    assert sorted(p.name for p in paths) == ["ep-1", "ep-2"]
    assert bag_topics(tmp_path / "ep-1") == {"/bi3d/keypose": (kp, 3),
                                             "/bi3d/joint_states": (kp, 1)}
    assert bag_topics(tmp_path / "ep-2") == {"/bi3d/keypose": (kp, 1)}
    meta = bag_metadata(tmp_path / "ep-1")
    assert meta == {"checkpoint": "c.pt", "episode_id": "ep-1", "task": "lift_tray",
                    "seed": "1", "result": "SUCCESS"}
