// GestusArms.cs: Unity drives a Humanoid character's arms from a live gestus
// session (WS /v1/sessions/{id}/frames, proto/stream-v1.md).
//
// Untested here: the machines gestus is built and tested on have no Unity.
// Written against Unity 2021.3+ (.NET Standard 2.1: System.Net.WebSockets).
//
// Use: add this component to the character (its Animator must have a
// Humanoid avatar), set `url` to the session, enter Play mode with the
// character in its T-pose (the avatar's Configure > Enforce T-Pose, or no
// animation playing on the first frame): its rest rotations are read then.
//
// The frames are on the `unity` profile (`?skeleton=unity`): Unity's
// left-handed, Y-up frame, facing +Z, every bone's rest the identity in a
// frame aligned with the character's. A frame's local rotation q becomes
// localRotation = parentRest⁻¹ · q · ownRest, both rests the bones' rotations
// relative to the character at start, so any Humanoid rig takes it whatever
// its bones' own axes. LateUpdate runs after the Animator, so the arms win.
using System;
using System.Globalization;
using System.Net.WebSockets;
using System.Text;
using System.Threading;
using System.Threading.Tasks;
using UnityEngine;

public class GestusArms : MonoBehaviour
{
    public string url = "ws://127.0.0.1:8040/v1/sessions/mic/frames?skeleton=unity";

    static readonly (string vrm, HumanBodyBones bone)[] Bones =
    {
        ("leftUpperArm", HumanBodyBones.LeftUpperArm),
        ("leftLowerArm", HumanBodyBones.LeftLowerArm),
        ("leftHand", HumanBodyBones.LeftHand),
        ("rightUpperArm", HumanBodyBones.RightUpperArm),
        ("rightLowerArm", HumanBodyBones.RightLowerArm),
        ("rightHand", HumanBodyBones.RightHand),
    };

    Transform[] bones;
    Quaternion[] parentRest, ownRest;
    readonly CancellationTokenSource cancel = new CancellationTokenSource();
    // The newest frame's text, written by the receiving task.
    volatile string latest;

    void Start()
    {
        var animator = GetComponent<Animator>();
        var root = Quaternion.Inverse(transform.rotation);
        bones = new Transform[Bones.Length];
        parentRest = new Quaternion[Bones.Length];
        ownRest = new Quaternion[Bones.Length];
        for (int i = 0; i < Bones.Length; i++)
        {
            var t = animator.GetBoneTransform(Bones[i].bone);
            if (t == null) { Debug.LogWarning($"gestus: no {Bones[i].bone} bone"); continue; }
            bones[i] = t;
            parentRest[i] = root * t.parent.rotation;
            ownRest[i] = root * t.rotation;
        }
        _ = Receive(cancel.Token);
    }

    async Task Receive(CancellationToken token)
    {
        using var socket = new ClientWebSocket();
        try
        {
            await socket.ConnectAsync(new Uri(url), token);
            var buffer = new byte[64 * 1024];
            var message = new StringBuilder();
            while (socket.State == WebSocketState.Open)
            {
                var r = await socket.ReceiveAsync(new ArraySegment<byte>(buffer), token);
                if (r.MessageType == WebSocketMessageType.Close) break;
                message.Append(Encoding.UTF8.GetString(buffer, 0, r.Count));
                if (!r.EndOfMessage) continue;
                var text = message.ToString();
                message.Clear();
                if (text.StartsWith("{\"type\":\"frame\"")) latest = text;
                else if (text.StartsWith("{\"type\":\"error\"")) Debug.LogError($"gestus: {text}");
            }
        }
        catch (Exception e) when (!(e is OperationCanceledException))
        {
            Debug.LogError($"gestus: {url}: {e.Message}");
        }
    }

    void LateUpdate()
    {
        var text = latest;
        if (text == null) return;
        for (int i = 0; i < Bones.Length; i++)
        {
            if (bones[i] == null || !TryQuaternion(text, Bones[i].vrm, out var q)) continue;
            bones[i].localRotation = Quaternion.Inverse(parentRest[i]) * q * ownRest[i];
        }
    }

    // `"name":[x,y,z,w]` in the frame's `bones`, without a JSON library
    // (JsonUtility cannot read a dictionary).
    static bool TryQuaternion(string text, string name, out Quaternion q)
    {
        q = Quaternion.identity;
        int at = text.IndexOf($"\"{name}\":[", StringComparison.Ordinal);
        if (at < 0) return false;
        at += name.Length + 4;
        int end = text.IndexOf(']', at);
        var parts = text.Substring(at, end - at).Split(',');
        if (parts.Length != 4) return false;
        var v = new float[4];
        for (int k = 0; k < 4; k++)
            if (!float.TryParse(parts[k], NumberStyles.Float, CultureInfo.InvariantCulture, out v[k])) return false;
        q = new Quaternion(v[0], v[1], v[2], v[3]);
        return true;
    }

    void OnDestroy() => cancel.Cancel();
}
