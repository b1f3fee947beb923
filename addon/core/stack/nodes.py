# SPDX-License-Identifier: GPL-3.0-or-later
"""The *TQ Step* node group: what a step is inside Blender's modifier stack.

Every step is a Geometry Nodes modifier using this one group (created once per file). Normally it
reads the positions the add-on computed from the step's hidden **helper** object (*Object Info*
in original space, *Sample Index* by vertex index, *Set Position*): UVs, vertex groups and every
other attribute of the incoming geometry stay. When the helper's point count differs from the
incoming geometry's (never computed, deleted, the topology changed) the selection is False and
the step passes its input through.

With its *Capture* input on (set only for the moment the add-on reads the step's input, see
``staging.py``) it passes its input through and stores the step's vertex group, as Blender's
modifiers above interpolated it, as the point attribute :data:`WEIGHT_ATTRIBUTE` — read with one
``foreach_get``.

Version 1 of the group (issue 16) had a *Probe* input instead of *Capture*; ``migration.py``
moves its modifiers to this version.
"""

import bpy

STEP_GROUP = "TQ Step"
GROUP_VERSION = 2
WEIGHT_ATTRIBUTE = "tq_weight"


def socket(group, name):
    """The identifier of ``group``'s input called ``name`` (KeyError when it has none)."""
    for item in group.interface.items_tree:
        if getattr(item, "in_out", None) == 'INPUT' and item.name == name:
            return item.identifier
    raise KeyError(name)


def get_input(md, name):
    try:
        return md[socket(md.node_group, name)]
    except (KeyError, TypeError, AttributeError):
        return None


def set_input(md, name, value):
    """Set a node input of modifier ``md``; True when it changed (assign only then: every
    assignment marks the data changed)."""
    ident = socket(md.node_group, name)
    if md.get(ident) != value:
        md[ident] = value
        return True
    return False


def is_step_modifier(md):
    return md.type == 'NODES' and md.node_group is not None and md.node_group.get("tq_role") == 'STEP'


def is_current(group):
    return group is not None and group.get("tq_version") == GROUP_VERSION


def step_group():
    """The file's node group of every TQ step at this version (created on first use)."""
    for g in bpy.data.node_groups:
        if g.get("tq_role") == 'STEP' and is_current(g):
            return g
    g = bpy.data.node_groups.new(STEP_GROUP, 'GeometryNodeTree')
    g["tq_role"] = 'STEP'
    g["tq_version"] = GROUP_VERSION
    for name, in_out, kind in (("Geometry", 'INPUT', 'NodeSocketGeometry'), ("Helper", 'INPUT', 'NodeSocketObject'),
                               ("Vertex Group", 'INPUT', 'NodeSocketString'), ("Capture", 'INPUT', 'NodeSocketBool'),
                               ("Geometry", 'OUTPUT', 'NodeSocketGeometry')):
        g.interface.new_socket(name, in_out=in_out, socket_type=kind)
    nodes, links = g.nodes, g.links
    gin, gout = nodes.new('NodeGroupInput'), nodes.new('NodeGroupOutput')
    # Normal: the helper's positions, by vertex index, when the point counts agree.
    helper = nodes.new('GeometryNodeObjectInfo')
    helper.transform_space = 'ORIGINAL'
    links.new(gin.outputs["Helper"], helper.inputs["Object"])
    n_in, n_helper = nodes.new('GeometryNodeAttributeDomainSize'), nodes.new('GeometryNodeAttributeDomainSize')
    links.new(gin.outputs[0], n_in.inputs[0])
    links.new(helper.outputs["Geometry"], n_helper.inputs[0])
    same = nodes.new('FunctionNodeCompare')
    same.data_type, same.operation = 'INT', 'EQUAL'
    links.new(n_in.outputs["Point Count"], same.inputs[2])
    links.new(n_helper.outputs["Point Count"], same.inputs[3])
    sample = nodes.new('GeometryNodeSampleIndex')
    sample.data_type, sample.domain = 'FLOAT_VECTOR', 'POINT'
    links.new(helper.outputs["Geometry"], sample.inputs["Geometry"])
    links.new(nodes.new('GeometryNodeInputPosition').outputs[0], sample.inputs["Value"])
    links.new(nodes.new('GeometryNodeInputIndex').outputs[0], sample.inputs["Index"])
    setpos = nodes.new('GeometryNodeSetPosition')
    links.new(gin.outputs[0], setpos.inputs["Geometry"])
    links.new(sample.outputs[0], setpos.inputs["Position"])
    links.new(same.outputs[0], setpos.inputs["Selection"])
    # Capture: the input as it is, with the step's vertex group stored as a point attribute.
    named = nodes.new('GeometryNodeInputNamedAttribute')
    named.data_type = 'FLOAT'
    links.new(gin.outputs["Vertex Group"], named.inputs["Name"])
    store = nodes.new('GeometryNodeStoreNamedAttribute')
    store.data_type, store.domain = 'FLOAT', 'POINT'
    store.inputs["Name"].default_value = WEIGHT_ATTRIBUTE
    links.new(gin.outputs[0], store.inputs["Geometry"])
    links.new(named.outputs["Attribute"], store.inputs["Value"])
    switch = nodes.new('GeometryNodeSwitch')
    switch.input_type = 'GEOMETRY'
    links.new(gin.outputs["Capture"], switch.inputs["Switch"])
    links.new(setpos.outputs[0], switch.inputs["False"])
    links.new(store.outputs[0], switch.inputs["True"])
    links.new(switch.outputs[0], gout.inputs[0])
    return g
