// upload.js - upload a .bvh file as a clip (PUT /clips/{id}, id from the
// file name), dropped on the page or chosen with the file picker. The admin
// token is asked once, in the page, and kept in sessionStorage; a refused
// token is forgotten. createUploader() is part of the state module (it
// writes state.upload); attachDrop() is the DOM half, used by input.js.

import { putClip } from './api.js';

const TOKEN_KEY = 'bvhd.adminToken';

// The upload part of the page state.
export function createUploadState() {
  return {
    status: 'idle', // idle | asking | sending | done | error
    id: null,
    message: '',    // what happened, for people
    error: '',      // the last refusal, as the page shows it
  };
}

// A clip id from a file name: the name without its extension, with the
// characters the server refuses replaced (ids are 1-128 of A-Z a-z 0-9 _ - .
// and do not start with '.').
export function clipIdFromFileName(name) {
  let id = name.replace(/\.bvh$/i, '').replace(/[^A-Za-z0-9_.-]/g, '_').replace(/^\.+/, '');
  if (!id) id = 'clip';
  return id.slice(0, 128);
}

// A refusal as one line: "422 bad_bvh: line 12: …".
function describe(error) {
  return error.status ? `${error.status} ${error.code}: ${error.message}` : error.message;
}

// The uploader: send(file) uploads one File and reports in state.upload.
//   state: the page state (writes state.upload)
//   hooks: {changed(), askToken(): Promise<string | null>, uploaded(info, id), uploadsEnabled()}
export function createUploader(state, hooks) {
  const upload = state.upload;

  const fail = (text) => {
    upload.status = 'error';
    upload.error = text;
    upload.message = text;
    hooks.changed();
  };

  const send = async (file) => {
    if (!/\.bvh$/i.test(file.name)) {
      fail(`"${file.name}" is not a .bvh file`);
      return;
    }
    const id = clipIdFromFileName(file.name);
    upload.id = id;
    upload.status = 'sending';
    upload.message = `reading ${file.name}…`;
    hooks.changed();
    const text = await file.text();
    let token = sessionStorage.getItem(TOKEN_KEY);
    if (!token) {
      // GET /clips says whether the server takes uploads ("uploads"); when
      // it does not, show the server's own refusal (403) rather than ask
      // for a token that cannot help
      if (!hooks.uploadsEnabled()) {
        try {
          await putClip(id, '', null);
        } catch (error) {
          fail(`upload of ${id} refused: ${describe(error)}`);
          return;
        }
      }
      upload.status = 'asking';
      upload.message = 'the server needs the admin token';
      hooks.changed();
      token = await hooks.askToken();
      if (!token) {
        upload.status = 'idle';
        upload.message = 'upload cancelled';
        hooks.changed();
        return;
      }
      sessionStorage.setItem(TOKEN_KEY, token);
    }
    upload.status = 'sending';
    upload.message = `uploading ${id}…`;
    hooks.changed();
    try {
      const info = await putClip(id, text, token);
      upload.status = 'done';
      upload.error = '';
      upload.message = `uploaded ${id}: ${info.joints.length} joints, ${info.frames} frames`;
      hooks.changed();
      hooks.uploaded(info, id);
    } catch (error) {
      if (error.status === 401 || error.status === 403) sessionStorage.removeItem(TOKEN_KEY);
      fail(`upload of ${id} refused: ${describe(error)}`);
    }
  };

  return {
    send(file) {
      return send(file).catch((error) => fail(`upload failed: ${error.message}`));
    },
  };
}

// Drops of files on `target`: hooks {dropping(on), file(File)}.
export function attachDrop(target, hooks) {
  let depth = 0;
  const hasFiles = (event) => event.dataTransfer && Array.from(event.dataTransfer.types || []).includes('Files');
  target.addEventListener('dragenter', (event) => {
    if (!hasFiles(event)) return;
    event.preventDefault();
    depth++;
    hooks.dropping(true);
  });
  target.addEventListener('dragover', (event) => {
    if (!hasFiles(event)) return;
    event.preventDefault();
    event.dataTransfer.dropEffect = 'copy';
  });
  target.addEventListener('dragleave', () => {
    depth = Math.max(0, depth - 1);
    if (depth === 0) hooks.dropping(false);
  });
  target.addEventListener('drop', (event) => {
    event.preventDefault();
    depth = 0;
    hooks.dropping(false);
    const file = event.dataTransfer && event.dataTransfer.files[0];
    if (file) hooks.file(file);
  });
}
