-- wrk_ik.lua - wrk script for bench/bench_http.sh: POST /ik with one body.
--
--   wrk -s bench/wrk_ik.lua URL -- BODY     (the request goes to /ik on URL's host)
--
-- BODY is the JSON request object (clip, frame, start, end, target); every
-- request of every connection sends the same bytes. The script sets wrk's
-- method, body and headers in init() and defines no request(), so wrk builds
-- the request text once per connection and sends it as it is, as it does for
-- the nginx target that runs no script: wrk shares the cores with the
-- server, and calling into Lua for every request would cost the IK row
-- client time the nginx row does not pay.

function init(args)
    local body = args[1]
    if body == nil or body == "" then
        io.stderr:write("wrk_ik.lua: pass the JSON body after --\n")
        os.exit(2)
    end
    wrk.method = "POST"
    wrk.path = "/ik" -- whatever path the URL has (soak.sh and the soak test pass the root)
    wrk.body = body
    wrk.headers["Content-Type"] = "application/json"
end
