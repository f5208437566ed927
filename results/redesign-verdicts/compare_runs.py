import csv,sys
TIMING={'solve_mean_ms','solve_max_ms','solve_total_ms'}
def rows(p):
    r=list(csv.DictReader(open(p)))
    return [{k:v for k,v in x.items() if k not in TIMING} for x in r]
a,b=rows(sys.argv[1]),rows(sys.argv[2])
diff=[(x,y) for x,y in zip(a,b) if x!=y]
print(f"{sys.argv[1]} vs {sys.argv[2]}: {len(a)} vs {len(b)} rows, {len(diff)} differ")
for x,y in diff[:5]:
    print({k:(x[k],y[k]) for k in x if x[k]!=y[k]}, x['method'],x['l_obs1'],x['u0'])
