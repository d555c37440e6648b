"""What every pam-arm package shares: the vocabulary (:mod:`~pam_arm_common.names`), the
parameter schema (:mod:`~pam_arm_common.schema`), the loop messages as bytes
(:mod:`~pam_arm_common.wire`), message definitions (:mod:`~pam_arm_common.msgdefs`), QoS as
values (:mod:`~pam_arm_common.qos`), a node's health as a value
(:mod:`~pam_arm_common.diagnostics`), sim-time conversion (:mod:`~pam_arm_common.simtime`) and
DDS domain isolation (:mod:`~pam_arm_common.isolation`): none of them imports rclpy. The rclpy
glue every node shares is in the subpackage :mod:`pam_arm_common.ros`.

The names a user imports from here: the schema's (``Config``, ``parameter``, ``specs``,
``from_parameters``, ``to_parameters``), ``claim_domain``, ``Qos`` and ``Report``.
"""

from pam_arm_common.diagnostics import Report
from pam_arm_common.isolation import claim_domain
from pam_arm_common.qos import Qos
from pam_arm_common.schema import Config, from_parameters, parameter, specs, to_parameters

__all__ = ["Config", "parameter", "specs", "from_parameters", "to_parameters", "claim_domain",
           "Qos", "Report"]
