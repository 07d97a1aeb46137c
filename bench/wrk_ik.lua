-- wrk_ik.lua - wrk script for bench/bench_http.sh: POST /ik with one body.
--
--   wrk -s bench/wrk_ik.lua URL -- BODY
--
-- BODY is the JSON request object (clip, frame, start, end, target); every
-- request of every connection sends the same bytes. The request text is
-- built once per wrk thread, so wrk spends no time formatting it.

local request_text

function init(args)
    local body = args[1]
    if body == nil or body == "" then
        io.stderr:write("wrk_ik.lua: pass the JSON body after --\n")
        os.exit(2)
    end
    request_text = wrk.format("POST", "/ik", { ["Content-Type"] = "application/json" }, body)
end

function request()
    return request_text
end
