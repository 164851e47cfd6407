"""rosbag2-compatible MCAP bags without rclpy: write (Jazzy layout), read, extract fields.

The node hands :class:`BagWriter` already-serialized CDR bytes; :func:`open_bag` reads
rosbag2 directories and bare .mcap files; :class:`FieldExtractor` decodes numeric fields.
"""

from tyre_ros.bag.cdr import FieldExtractor
from tyre_ros.bag.errors import BagError
from tyre_ros.bag.msgdefs import MessageDefinition, message_definition
from tyre_ros.bag.qos import QosProfile
from tyre_ros.bag.reader import Bag, BagMessage, TopicInfo, open_bag
from tyre_ros.bag.writer import BagWriter

__all__ = ['Bag', 'BagError', 'BagMessage', 'BagWriter', 'FieldExtractor', 'MessageDefinition',
           'QosProfile', 'TopicInfo', 'message_definition', 'open_bag']
