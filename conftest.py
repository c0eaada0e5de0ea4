"""Session-wide test set-up: an isolated DDS domain so that parallel runs and other users do not meet.

A ROS_DOMAIN_ID already in the environment is kept (developers running side by side pick their own);
otherwise the session draws one at random.
"""

import os
import random

if 'ROS_DOMAIN_ID' not in os.environ:
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(10, 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
