import json,sys,time
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from h import *
a=Admin()
pkg=json.load(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'studies', 'demo', 'study.json')))
n=int(sys.argv[1])
p=dict(pkg); p['slug']=f'm{n}'; p['methods']=(pkg['methods']*n)[:n]
t=time.time(); st,h,b=a.upload('/admin/studies',json.dumps(p).encode()); print(n,'methods:',st,f'{time.time()-t:.1f}s',b[:200])
