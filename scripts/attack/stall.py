"""Stalled clients: N trial posts whose body never comes, M connections with unfinished
headers, K idle keep-alive connections; then an ordinary participant's post, and after
`wait` seconds how many of the stalled connections the server still holds open."""
import socket, sys, time, json, re, uuid, select
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import h
from h import req
port=int(sys.argv[1]); n_body=int(sys.argv[2]); n_head=int(sys.argv[3]); n_idle=int(sys.argv[4]); wait=float(sys.argv[5])
h.PORT=port
def part(pid):
    st,hs,b=req('GET',f'/s/demo?PROLIFIC_PID={pid}')
    tok=re.search(r'[0-9a-f]{32}',b.decode()).group(0)
    req('POST',f'/api/p/{tok}/consent',{}); req('POST',f'/api/p/{tok}/register',{"age":30,"gender":"female"})
    return tok, json.loads(req('GET',f'/api/p/{tok}')[2])
h.SOURCE=None
tok,prog=part('stall'+uuid.uuid4().hex[:8])
socks=[]
def conn():
    s=socket.create_connection(('127.0.0.1',port)); socks.append(s); return s
for i in range(n_body):
    s=conn(); s.sendall(f'POST /api/p/{tok}/trials HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{{"idem'.encode())
for i in range(n_head):
    s=conn(); s.sendall(b'GET /healthz HTTP/1.1\r\nHost: x\r\n')
for i in range(n_idle):
    s=conn(); s.sendall(b'GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'); s.recv(4096)
time.sleep(1)
h.SOURCE='127.0.0.2'  # another client
tok2,prog2=part('victim'+uuid.uuid4().hex[:8])
t=[t for t in prog2['trials'] if t['part']=='shape'][0]
t0=time.time()
st,_,b=req('POST',f'/api/p/{tok2}/trials',{"idempotency_key":str(uuid.uuid4()),"trial_key":t['key'],"time_ms":1000,"response":{"normal":[0,0.6,0.8]}})
print(f'another participant\'s post with {n_body} stalled bodies: {st} in {time.time()-t0:.2f}s {b[:80]}')
def open_count():
    alive=0
    for s in socks:
        try:
            s.setblocking(False)
            d=s.recv(65536)
            if d==b'': continue
            alive+=1  # got data (e.g. an error response) but not closed
        except BlockingIOError:
            alive+=1
        except (ConnectionResetError, OSError):
            pass
    return alive
start=time.time()
while time.time()-start<wait:
    time.sleep(min(5, wait))
    print(f'after {time.time()-start:.0f}s: {open_count()} of {len(socks)} stalled connections still open', flush=True)
