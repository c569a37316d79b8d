// AudioWorklet processor: hands the main thread the microphone's samples in
// chunks of `chunkFrames` (mono f32; the node's channelCount 1 makes the
// graph mix the input down). Runs on the audio rendering thread, so it only
// copies and posts (transferring each chunk's buffer, no copy on the way).
class GestusCapture extends AudioWorkletProcessor {
  constructor(options) {
    super();
    this.chunkFrames = Math.max(128, options.processorOptions?.chunkFrames ?? 960);
    this.chunk = new Float32Array(this.chunkFrames);
    this.filled = 0;
    this.stopped = false;
    this.port.onmessage = (e) => {
      if (e.data === "stop") this.stopped = true;
    };
  }

  process(inputs) {
    const channel = inputs[0]?.[0];
    if (channel) {
      let i = 0;
      while (i < channel.length) {
        const take = Math.min(channel.length - i, this.chunkFrames - this.filled);
        this.chunk.set(channel.subarray(i, i + take), this.filled);
        this.filled += take;
        i += take;
        if (this.filled === this.chunkFrames) {
          this.port.postMessage(this.chunk.buffer, [this.chunk.buffer]);
          this.chunk = new Float32Array(this.chunkFrames);
          this.filled = 0;
        }
      }
    }
    return !this.stopped;
  }
}

registerProcessor("gestus-capture", GestusCapture);
