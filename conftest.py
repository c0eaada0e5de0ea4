"""Session-wide test set-up: an isolated DDS domain so that parallel runs and other users do not meet."""

import os
import random

if 'PANTILT_TEST_DOMAIN' not in os.environ:
    os.environ['PANTILT_TEST_DOMAIN'] = '1'
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(10, 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
