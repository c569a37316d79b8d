# gestus_arms.gd: Godot 4 drives a humanoid Skeleton3D's arms from a live
# gestus session (WS /v1/sessions/{id}/frames, proto/stream-v1.md).
#
# Untested here: the machines gestus is built and tested on have no Godot.
# Written against Godot 4.2+ (WebSocketPeer, Skeleton3D.set_bone_pose_rotation).
#
# Use: add a Node to the scene, attach this script, point `skeleton` at the
# character's Skeleton3D and `url` at the session. The skeleton's bones must
# carry Godot's humanoid names (SkeletonProfileHumanoid: LeftUpperArm, ...;
# the importer's Retarget > Bone Map gives them) and its rest must be a
# T-pose facing +Z (the importer's "Fix Silhouette" makes one).
#
# The frames are on the `vrm` profile (`?skeleton=vrm`): right-handed, Y up,
# facing +Z like Godot's humanoid, every bone's rest the identity in a frame
# aligned with the world. A frame's local rotation q then becomes the bone's
# pose as  parent_rest⁻¹ · q · own_rest,  with both rests the bones' global
# rest rotations, so any rig whose rest is a T-pose takes it, whatever its
# bones' own axes.
extends Node

@export var skeleton: Skeleton3D
@export var url := "ws://127.0.0.1:8040/v1/sessions/mic/frames?skeleton=vrm"

const BONES := {
	"leftUpperArm": "LeftUpperArm",
	"leftLowerArm": "LeftLowerArm",
	"leftHand": "LeftHand",
	"rightUpperArm": "RightUpperArm",
	"rightLowerArm": "RightLowerArm",
	"rightHand": "RightHand",
}

var _socket := WebSocketPeer.new()
# VRM bone name -> [bone index, parent's global rest rotation, own global rest rotation]
var _rests := {}


func _ready() -> void:
	for vrm_name in BONES:
		var index := skeleton.find_bone(BONES[vrm_name])
		if index < 0:
			push_warning("gestus: the skeleton has no bone %s" % BONES[vrm_name])
			continue
		var parent := skeleton.get_bone_parent(index)
		var parent_rest := Quaternion.IDENTITY
		if parent >= 0:
			parent_rest = skeleton.get_bone_global_rest(parent).basis.get_rotation_quaternion()
		var own_rest := skeleton.get_bone_global_rest(index).basis.get_rotation_quaternion()
		_rests[vrm_name] = [index, parent_rest, own_rest]
	# A subscriber only reads; frames are ~1 KB, 40 a second.
	_socket.inbound_buffer_size = 1 << 20
	var error := _socket.connect_to_url(url)
	if error != OK:
		push_error("gestus: cannot connect to %s (%s)" % [url, error_string(error)])


func _process(_delta: float) -> void:
	_socket.poll()
	if _socket.get_ready_state() == WebSocketPeer.STATE_CLOSED:
		return
	# Only the newest frame matters to the pose; the others are skipped.
	var latest = null
	while _socket.get_available_packet_count() > 0:
		var message = JSON.parse_string(_socket.get_packet().get_string_from_utf8())
		if message is Dictionary:
			match message.get("type"):
				"frame":
					latest = message
				"error":
					push_error("gestus: %s: %s" % [message["code"], message["message"]])
	if latest == null:
		return
	for vrm_name in _rests:
		var q = latest["bones"].get(vrm_name)
		if q == null:
			continue
		var rest: Array = _rests[vrm_name]
		var local := Quaternion(q[0], q[1], q[2], q[3])
		skeleton.set_bone_pose_rotation(rest[0], rest[1].inverse() * local * rest[2])
