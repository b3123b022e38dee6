"""Message types as a bag stores them: the ``ros2msg`` definitions and RIHS01 type hashes from
rosbags' ROS 2 Jazzy typestore."""

from __future__ import annotations

import functools

from maglev_tools.interfaces import split_type


@functools.lru_cache(maxsize=1)
def typestore():
    """rosbags' typestore of ROS 2 Jazzy (made once; read only here)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _full_name(name: str) -> str:
    package, kind, typ = split_type(name)
    return f"{package}/{kind}/{typ}"


def message_definition(name: str) -> str:
    """The ``ros2msg`` definition of type ``name`` stored in its MCAP schema: the type's fields,
    then every type it uses after a line of 80 ``=`` and ``MSG: pkg/Type``, as rosbags
    generates it from its Jazzy typestore. ValueError for a type the typestore does not know."""
    from rosbags.typesys import TypesysError

    full = _full_name(name)
    try:
        return typestore().generate_msgdef(full, ros_version=2)[0]
    except (TypesysError, KeyError):
        raise ValueError(f"no message definition for {name!r}: rosbags' ROS 2 Jazzy typestore "
                         "does not know the type") from None


def type_hash(name: str) -> str:
    """The RIHS01 type hash of ``name`` from rosbags' Jazzy typestore ('' for a type it does not
    know)."""
    try:
        return typestore().hash_rihs01(_full_name(name))
    except (KeyError, ValueError):
        return ""
