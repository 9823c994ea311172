// The participant's WebSocket: parsed messages in, JSON out, and reconnection after a drop
// (0.5 s, 1 s, 2 s, ... up to 5 s apart). The server decides what a drop does to a trial.

import { parseServerMessage } from "./protocol.js";

/** Longest wait between two reconnection attempts [ms]. */
export const MAX_RETRY_MS = 5000;

/** Close codes after which reconnecting cannot help. A refused handshake shows as 1006 instead:
 * the page asks the HTTP API why (see join.js). 4409: another tab or window of the participant took
 * over (this page stops sending); 1009: a message too big for the server. */
const FATAL_CODES = new Set([4403, 4409, 1008, 1009]);

export class Connection {
  /**
   * url: ws(s)://host/ws?token=...; handlers: onMessage(message), onOpen(), onDrop(attempt),
   * onFatal(reason).
   */
  constructor(url, handlers) {
    this.url = url;
    this.handlers = handlers;
    this.socket = null;
    this.attempt = 0;
    this.closed = false;
    this._open();
  }

  get open() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  /** Send a message object as JSON; false when the socket is not open. */
  send(message) {
    if (!this.open) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }

  /** Close for good (no reconnection). */
  close() {
    this.closed = true;
    if (this.socket) this.socket.close(1000, "page closed");
  }

  _open() {
    const socket = new WebSocket(this.url);
    this.socket = socket;
    socket.addEventListener("open", () => {
      this.attempt = 0;
      this.handlers.onOpen?.();
    });
    socket.addEventListener("message", (event) => {
      let message;
      try {
        message = parseServerMessage(event.data);
      } catch (error) {
        console.warn("ignored a server message:", error.message);
        return;
      }
      this.handlers.onMessage?.(message);
    });
    socket.addEventListener("close", (event) => {
      if (this.socket !== socket || this.closed) return;
      this.socket = null;
      if (FATAL_CODES.has(event.code)) {
        this.handlers.onFatal?.(event.reason || "the server refused this connection", event.code);
        return;
      }
      this.attempt += 1;
      this.handlers.onDrop?.(this.attempt);
      const delay = Math.min(MAX_RETRY_MS, 500 * 2 ** (this.attempt - 1));
      setTimeout(() => this.closed || this._open(), delay);
    });
  }
}
