"""``python -m sb3_cair.record_video``: rl-zoo3's record_video script with CAIR, DQN-TAMER and the tasks registered
(see :mod:`sb3_cair.zoo`); writes a video of a trained agent, headless."""

from sb3_cair.zoo import record_video

if __name__ == "__main__":
    record_video()
