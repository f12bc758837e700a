"""Whether the shipped middleware can authenticate the graph's publishers (issue 32, item 3): DDS Security.

A keystore with one enclave is made with openssl (an ECDSA P-256 CA; the enclave's identity certificate and key;
governance and permissions documents signed by the CA, as S/MIME), and a process creates a node with
``ROS_SECURITY_ENABLE=true``. The Fast DDS of the pinned wheels (``rmw_fastrtps_cpp``, Fast DDS 2.14) is built
without its security plugins: rmw refuses to create the node ("This Fast DDS version doesn't have the security
libraries"), with either strategy. docs/reliability.md says what a lab does instead. The same process without
``ROS_SECURITY_ENABLE`` creates its node: the failure is the security, not the script.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from support.ros import TEST_DOMAIN_ID

pytestmark = pytest.mark.ros

ENCLAVE = "/avr_probe"

GOVERNANCE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules><domain_rule>
    <domains><id_range><min>0</min><max>230</max></id_range></domains>
    <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
    <enable_join_access_control>true</enable_join_access_control>
    <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
    <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
    <rtps_protection_kind>SIGN</rtps_protection_kind>
    <topic_access_rules><topic_rule>
      <topic_expression>*</topic_expression>
      <enable_discovery_protection>true</enable_discovery_protection>
      <enable_liveliness_protection>true</enable_liveliness_protection>
      <enable_read_access_control>true</enable_read_access_control>
      <enable_write_access_control>true</enable_write_access_control>
      <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
      <data_protection_kind>ENCRYPT</data_protection_kind>
    </topic_rule></topic_access_rules>
  </domain_rule></domain_access_rules>
</dds>
"""

PERMISSIONS = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions><grant name="{enclave}">
    <subject_name>CN=avr_probe</subject_name>
    <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2100-01-01T00:00:00</not_after></validity>
    <allow_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <publish><topics><topic>*</topic></topics></publish>
      <subscribe><topics><topic>*</topic></topics></subscribe>
    </allow_rule>
    <default>DENY</default>
  </grant></permissions>
</dds>
"""

NODE = "import rclpy; rclpy.init(); n = rclpy.create_node('avr_probe'); print('node created'); rclpy.shutdown()"


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_keystore(root: Path) -> Path:
    """A keystore with the enclave ``ENCLAVE``, as sros2 lays it out, made with the openssl command."""
    enclave = root / "enclaves" / ENCLAVE.strip("/")
    for d in (root / "public", root / "private", enclave):
        d.mkdir(parents=True)
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", "private/ca.key.pem", cwd=root)
    _openssl("req", "-new", "-x509", "-key", "private/ca.key.pem", "-out", "public/ca.cert.pem", "-days", "30",
             "-subj", "/CN=avr_test_ca", cwd=root)
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", f"{enclave}/key.pem", cwd=root)
    _openssl("req", "-new", "-key", f"{enclave}/key.pem", "-out", "enclave.csr", "-subj", "/CN=avr_probe", cwd=root)
    _openssl("x509", "-req", "-in", "enclave.csr", "-CA", "public/ca.cert.pem", "-CAkey", "private/ca.key.pem",
             "-CAcreateserial", "-out", f"{enclave}/cert.pem", "-days", "30", cwd=root)
    (root / "governance.xml").write_text(GOVERNANCE)
    (root / "permissions.xml").write_text(PERMISSIONS.format(enclave=ENCLAVE))
    for doc in ("governance", "permissions"):
        _openssl("smime", "-sign", "-text", "-in", f"{doc}.xml", "-out", f"{enclave}/{doc}.p7s", "-signer",
                 "public/ca.cert.pem", "-inkey", "private/ca.key.pem", cwd=root)
    for name in ("identity_ca", "permissions_ca"):
        shutil.copy(root / "public" / "ca.cert.pem", enclave / f"{name}.cert.pem")
    return root


def _create_node(keystore: Path, **security: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(TEST_DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_SECURITY_KEYSTORE=str(keystore), ROS_SECURITY_ENCLAVE_OVERRIDE=ENCLAVE, **security)
    return subprocess.run([sys.executable, "-c", NODE], env=env, capture_output=True, text=True, timeout=60)


def test_the_shipped_fast_dds_has_no_dds_security(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("no openssl command to make the keystore with")
    keystore = make_keystore(tmp_path / "keystore")
    plain = _create_node(keystore)
    assert plain.returncode == 0 and "node created" in plain.stdout, plain.stderr
    for strategy in ("Enforce", "Permissive"):
        secured = _create_node(keystore, ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY=strategy)
        assert f"Found security directory: {keystore}/enclaves{ENCLAVE}" in secured.stderr, secured.stderr
        # the day the wheels ship Fast DDS with its security plugins this fails: then write the recipe
        assert secured.returncode != 0 and "node created" not in secured.stdout, (strategy, secured.stdout)
        assert "This Fast DDS version doesn't have the security libraries" in secured.stderr, secured.stderr
