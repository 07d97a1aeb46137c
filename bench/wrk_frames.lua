-- wrk_frames.lua - wrk script for bench/soak.sh and tests/e2e/soak.test.mjs:
-- GET /clips/CLIP/frames/N, N cycling over every frame of the clip.
--
--   wrk -s bench/wrk_frames.lua URL -- CLIP FRAMES
--
-- Each wrk thread builds the FRAMES request texts once and cycles through
-- them, starting at a thread-specific frame, so wrk spends no time
-- formatting and the server's frame cache sees every frame.

local requests = {}
local next_index = 1

function init(args)
    local clip, frames = args[1], tonumber(args[2])
    if clip == nil or frames == nil or frames < 1 then
        io.stderr:write("wrk_frames.lua: pass CLIP FRAMES after --\n")
        os.exit(2)
    end
    for n = 0, frames - 1 do
        requests[n + 1] = wrk.format("GET", "/clips/" .. clip .. "/frames/" .. n)
    end
    next_index = math.random(frames)
end

function request()
    local text = requests[next_index]
    next_index = next_index % #requests + 1
    return text
end
